// Internal to the solver (not installed): steps 2-5 of Lift() with alpha
// given, for callers that have run ValidateObservation() already
// (LiftAndRefine, once for all its yaw starts).
#pragma once

#include "solver/cad_template.h"
#include "solver/camera.h"
#include "solver/lifting.h"
#include "solver/object_observation.h"

namespace keylift::internal {

LiftStatus LiftValidated(const ObjectObservation& observation,
                         const CadTemplate& cad_template,
                         const Camera& camera,
                         double alpha,
                         bool alpha_guessed,
                         const LiftOptions& options,
                         LiftResult* result);

}  // namespace keylift::internal

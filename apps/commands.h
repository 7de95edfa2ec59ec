// The keylift sub-commands. Each RunXxx(argc, argv) parses its own flags
// (argv[0] is the sub-command name), returns the process exit code, and lives
// in keylift_apps (a library) so tests can call it. apps/keylift_main.cc only
// dispatches.
#pragma once

namespace keylift {

// keylift demo: the detector demo with the network, `--solver` (or a build
// without the network) the solver-only demo.
int RunDemo(int argc, char** argv);
int RunSolverDemo(int argc, char** argv);
int RunEval(int argc, char** argv);
int RunRefine(int argc, char** argv);
int RunSynth(int argc, char** argv);
int RunTemplates(int argc, char** argv);
int RunLabel(int argc, char** argv);
int RunShow(int argc, char** argv);
int RunMerge(int argc, char** argv);
// Only with KEYLIFT_WITH_NETWORK (KEYLIFT_HAVE_NETWORK defined).
int RunTrain(int argc, char** argv);
int RunDetect(int argc, char** argv);
int RunCalibrate(int argc, char** argv);
int RunDetectorDemo(int argc, char** argv);

}  // namespace keylift

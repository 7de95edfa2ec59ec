// Calls a keylift sub-command (RunXxx) with an argv built from strings, the
// way apps/keylift_main.cc does: args[0] is the sub-command's name.
#pragma once

#include <string>
#include <vector>

namespace keylift::testing {

inline int RunCommand(int (*command)(int, char**), std::vector<std::string> args) {
  std::vector<char*> argv;
  for (std::string& a : args) argv.push_back(a.data());
  return command(static_cast<int>(argv.size()), argv.data());
}

}  // namespace keylift::testing

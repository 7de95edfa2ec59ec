#include <iostream>

#include "apps/commands.h"

namespace keylift {

// Work in progress (issue 2): replaced by the real command before it lands.
int RunDemo(int, char**) {
  std::cerr << "keylift demo: not built yet\n";
  return 1;
}

}  // namespace keylift

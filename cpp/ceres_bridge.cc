#include "ceres_bridge.h"
#include <ceres/ceres.h>
namespace glomesh {
rust::String ceres_version() { return rust::String(CERES_VERSION_STRING); }
}

#pragma once
#include "rust/cxx.h"
namespace glomesh {
rust::String ceres_version();
}

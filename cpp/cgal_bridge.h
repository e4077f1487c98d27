#pragma once
#include "rust/cxx.h"
namespace glomesh {
rust::String cgal_version();
}

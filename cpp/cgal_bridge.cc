#include "cgal_bridge.h"
#include <CGAL/version.h>
namespace glomesh {
rust::String cgal_version() { return rust::String(CGAL_VERSION_STR); }
}

#include "markerfill/protocol/version.hpp"

#include "markerfill/server/daemon.hpp"

int main(int argc, char** argv) { return markerfill::server::daemon_main(argc, argv); }

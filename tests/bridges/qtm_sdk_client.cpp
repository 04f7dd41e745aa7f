// A QTM client built on Qualisys' own C++ RT SDK (../shared/peers/qualisys_cpp_sdk), for the
// serve qtm tests: connects, reads the General and 3D parameters, streams frames and prints
// what the SDK decoded, one line each:
//   frequency F / labels N / label NAME / streaming / frame NUMBER x y z [residual] ...
// Usage: qtm_sdk_client HOST BASE_PORT FRAMES 3d|3dres [RECONNECT_AFTER]
// (BASE_PORT is QTM's base port: the SDK connects to BASE_PORT + 1 for little endian.)
#include <RTPacket.h>
#include <RTProtocol.h>

#include <cstdio>
#include <cstdlib>
#include <cstring>
#include <string>

namespace {

bool start(CRTProtocol& rt, const char* host, unsigned short base_port, bool residual) {
  if (!rt.Connect(host, base_port)) {
    std::printf("error connect: %s\n", rt.GetErrorString());
    return false;
  }
  if (!rt.ReadGeneralSettings()) {
    std::printf("error general: %s\n", rt.GetErrorString());
    return false;
  }
  bool available = false;
  if (!rt.Read3DSettings(available) || !available) {
    std::printf("error 3d: %s\n", rt.GetErrorString());
    return false;
  }
  std::printf("frequency %u\n", rt.GetSystemFrequency());
  std::printf("labels %u\n", rt.Get3DLabeledMarkerCount());
  for (unsigned int i = 0; i < rt.Get3DLabeledMarkerCount(); ++i) {
    std::printf("label %s\n", rt.Get3DLabelName(i));
  }
  const unsigned int component =
      residual ? CRTProtocol::cComponent3dRes : CRTProtocol::cComponent3d;
  if (!rt.StreamFrames(CRTProtocol::EStreamRate::RateAllFrames, 0, 0, nullptr, component)) {
    std::printf("error stream: %s\n", rt.GetErrorString());
    return false;
  }
  std::printf("streaming\n");
  std::fflush(stdout);
  return true;
}

}  // namespace

int main(int argc, char** argv) {
  if (argc < 5) {
    std::fprintf(stderr, "usage: qtm_sdk_client HOST BASE_PORT FRAMES 3d|3dres [RECONNECT]\n");
    return 2;
  }
  const char* host = argv[1];
  const auto base_port = static_cast<unsigned short>(std::atoi(argv[2]));
  const long frames = std::atol(argv[3]);
  const bool residual = std::strcmp(argv[4], "3dres") == 0;
  const long reconnect_after = argc > 5 ? std::atol(argv[5]) : -1;
  CRTProtocol rt;
  if (!start(rt, host, base_port, residual)) return 1;
  long got = 0;
  long since_connect = 0;
  while (got < frames) {
    CRTPacket::EPacketType type;
    if (rt.Receive(type, true, 10000000) != CNetwork::ResponseType::success) {
      std::printf("error receive: %s\n", rt.GetErrorString());
      return 1;
    }
    if (type != CRTPacket::PacketData) continue;
    CRTPacket* packet = rt.GetRTPacket();
    std::string line = "frame " + std::to_string(packet->GetFrameNumber());
    char number[64];
    const unsigned int count =
        residual ? packet->Get3DResidualMarkerCount() : packet->Get3DMarkerCount();
    for (unsigned int i = 0; i < count; ++i) {
      float x = 0, y = 0, z = 0, r = 0;
      if (residual) {
        packet->Get3DResidualMarker(i, x, y, z, r);
        std::snprintf(number, sizeof number, " %.9g %.9g %.9g %.9g", x, y, z, r);
      } else {
        packet->Get3DMarker(i, x, y, z);
        std::snprintf(number, sizeof number, " %.9g %.9g %.9g", x, y, z);
      }
      line += number;
    }
    std::printf("%s\n", line.c_str());
    ++got;
    if (++since_connect == reconnect_after) {
      std::printf("disconnecting\n");
      std::fflush(stdout);
      rt.Disconnect();
      if (!start(rt, host, base_port, residual)) return 1;
      since_connect = -1000000000;  // once
    }
  }
  rt.StreamFramesStop();
  rt.Disconnect();
  return 0;
}

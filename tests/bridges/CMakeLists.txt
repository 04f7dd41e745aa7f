# Tests for bridges/: NatNet decoder golden tests (bundled packets; the recorded session in
# ../shared/data/natnet when present) and the bridge commands over loopback.
markerfill_add_test(bridges_natnet_decoder_test
                    SOURCES natnet_decoder_test.cpp pcapng_reader.cpp LIBS markerfill::bridges)

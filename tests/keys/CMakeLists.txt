# Tests for keys/: CURVE key files written and read back in a temporary folder.
markerfill_add_test(keys_curve_keys_test SOURCES curve_keys_test.cpp LIBS markerfill::keys)

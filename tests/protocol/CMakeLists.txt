# Tests for protocol/.

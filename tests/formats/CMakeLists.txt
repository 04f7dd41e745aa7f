# Tests for formats/.

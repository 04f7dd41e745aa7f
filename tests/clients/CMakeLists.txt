# Tests for clients/.

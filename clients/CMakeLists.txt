# clients: the markerfill command-line tool.

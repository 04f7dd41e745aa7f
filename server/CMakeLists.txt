# server: markerfilld, owns sockets, signals and timers. (Filled in by the streaming issue.)

room: 10
wall: 0

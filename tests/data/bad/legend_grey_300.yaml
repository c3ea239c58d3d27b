room: 300
corridor: 100
doorway: 50

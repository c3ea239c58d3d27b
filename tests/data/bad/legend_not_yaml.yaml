room: {grey: 1
corridor: 2

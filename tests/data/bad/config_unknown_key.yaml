map:
  max_cell: 1000

mapp:
  max_cells: 1000

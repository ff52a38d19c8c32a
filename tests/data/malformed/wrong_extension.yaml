description = "malformed case"
[reference]
points = [[0.0, 0.0], [20.0, 0.0], [40.0, 0.0]]

[[regions]]
label = "drivable"
band = { from_s = -5.0, to_s = 55.0, right = -2.0, left = 2.0 }

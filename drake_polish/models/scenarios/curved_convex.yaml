# The nominal station (nominal.yaml's defaults) with a curved workpiece in place of the plate:
# a convex cylindrical section, radius 200 mm, axis along the plate's x (the strokes cross its curvature).
# The mesh (models/workpiece/curved_convex.obj, written by `python -m drake_polish.sim.surface`) is a
# closed 300 x 200 mm slab in the plate's surface frame S: origin on the top surface at its
# centre, z the outward normal there; workpiece.p_BS / rpy_BS pose S as they pose the plate.
workpiece:
  p_BS: [0.55, 0.0, 0.10]
  rpy_BS: [0.0, 0.0, 0.0]
  mesh: package://drake_polish/workpiece/curved_convex.obj

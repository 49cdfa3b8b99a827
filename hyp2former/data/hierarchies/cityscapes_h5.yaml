# Cityscapes H5 (5 levels): H4 with every group split one level further, so that all leaves
# stay at level 0. Choices (this project's; the paper's figure is missing from its source):
#   human -> pedestrian [person] / riding [rider]
#   vehicle -> four-wheeled [car, truck, bus] / rail [train] / two-wheeled [motorcycle, bicycle]
#   flat -> road-like [road] / other-flat [sidewalk]
#   construction -> building-like [building] / barrier [wall, fence]
#   object-stuff -> pole-like [pole] / signal [traffic light, traffic sign]
#   nature -> plants [vegetation] / ground-cover [terrain]
#   sky-region -> open-sky [sky]
# Several intermediate nodes have a single child: the paper notes H5 over-fragments Cityscapes.
root:
  object:
    human:
      pedestrian: [person]
      riding: [rider]
    vehicle:
      four-wheeled: [car, truck, bus]
      rail: [train]
      two-wheeled: [motorcycle, bicycle]
  background:
    flat:
      road-like: [road]
      other-flat: [sidewalk]
    construction:
      building-like: [building]
      barrier: [wall, fence]
    object-stuff:
      pole-like: [pole]
      signal: [traffic light, traffic sign]
    nature:
      plants: [vegetation]
      ground-cover: [terrain]
    sky-region:
      open-sky: [sky]
  ignored: []

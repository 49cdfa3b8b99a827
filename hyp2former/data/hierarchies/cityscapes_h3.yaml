# Cityscapes H3 (3 levels): root -> {object, background, ignored} -> the 19 train classes.
# The paper's figure for this file is missing from its source; this project defines it:
# every thing (hasInstances) class directly under `object`, every stuff class under
# `background`, so all things share one `object` proxy (the paper's "coarse abstraction").
# Leaf names are cityscapesscripts' label names (trainId order does not matter here).
root:
  object: [person, rider, car, truck, bus, train, motorcycle, bicycle]
  background: [road, sidewalk, building, wall, fence, pole, traffic light, traffic sign, vegetation, terrain, sky]
  ignored: []

# Cityscapes H4 (4 levels, the paper's main hierarchy): root -> {object, background, ignored}
# -> Cityscapes category group -> class. Groups follow cityscapesscripts' `category` field:
# human, vehicle (things); flat, construction, object-stuff (pole, traffic light, traffic sign;
# renamed from Cityscapes' `object` because `object` is the things' top node), nature, and
# sky-region (renamed from `sky`, which is a class name; node names must be unique).
root:
  object:
    human: [person, rider]
    vehicle: [car, truck, bus, train, motorcycle, bicycle]
  background:
    flat: [road, sidewalk]
    construction: [building, wall, fence]
    object-stuff: [pole, traffic light, traffic sign]
    nature: [vegetation, terrain]
    sky-region: [sky]
  ignored: []

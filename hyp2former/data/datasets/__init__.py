"""The dataset families, one module each: ``shapes_ow`` (embedded, generated), open-world COCO and
EOPSN's protocols (:mod:`.coco_openworld`), Cityscapes and Lost&Found (:mod:`.cityscapes`). Each
registers through :func:`hyp2former.data.core.openworld.register_openworld_panoptic`."""

"""The dataset families in detectron2's catalogs, one module each: ``shapes_ow`` (embedded,
generated), open-world COCO and EOPSN's protocols (:mod:`.coco_openworld`), Cityscapes and
Lost&Found (:mod:`.cityscapes`). The real families' files and registrations are
:mod:`hyp2former_data` (no torch); each is put in the catalogs by
:func:`hyp2former.data.core.panoptic.register`."""

"""Preparing and checking data (the open-world split, the hierarchy files and their commands,
which need no torch, are :mod:`hyp2former_data`): the COCO and Lost&Found preparations
(:mod:`.prepare_coco_openworld`, :mod:`.prepare_lostandfound`), the dataset check (:mod:`.check`),
and the commands over them, one ``*_cli`` module each (:mod:`.prepare_coco_cli`,
:mod:`.prepare_lostandfound_cli`, :mod:`.check_cli`, :mod:`.coco_hierarchy_cli`)."""

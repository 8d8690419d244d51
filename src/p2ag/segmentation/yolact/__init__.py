"""YOLACT (Bolya et al., 2019) instance segmentation of tomatoes.

Modules: ``config`` (model configuration), ``boxes`` (anchors, box coding, matching, Fast NMS),
``model`` (backbones + FPN + protonet + prediction head, torch), ``loss`` (the paper's losses),
``data`` (COCO loading and augmentation), ``train`` (training loop), ``export`` (ONNX),
``postprocess`` (numpy Fast NMS and mask assembly) and ``runtime`` (onnxruntime segmenter).

Only ``config``, ``boxes`` (numpy part), ``postprocess`` and ``runtime`` are on the inference
path; they need no torch.
"""

"""Scores that any layer may compute (COCO AP with pycocotools); below the stages that train with
them and the evaluation that reports them. Depends only on ``p2ag.types``."""

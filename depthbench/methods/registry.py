"""The depth methods, declared by name (imported lazily on use)."""

from __future__ import annotations

from depthbench.core.registry import Registry

__all__ = ["METHODS"]

METHODS: Registry = Registry("method")

METHODS.declare("selftune", "depthbench.methods.selftune:SelfTune",
                "SelfTune: relative-depth student fine-tuned to metric depth on VIO poses")
METHODS.declare("monodepth2", "depthbench.methods.monodepth2:Monodepth2",
                "Monodepth2-style self-supervision from scratch with given (VIO) poses")
METHODS.declare("sparse-completion", "depthbench.methods.sparse_completion:SparseCompletion",
                "SelfDeco-style self-supervised completion from image + sparse VIO depth")
METHODS.declare("vi-depth-ga", "depthbench.methods.vi_depth_ga:ViDepthGlobalAlignment",
                "VI-Depth global alignment of teacher inverse depth to sparse VIO depth")
METHODS.declare("teacher-median", "depthbench.methods.teacher_median:TeacherMedian",
                "the pretrained relative-depth teacher with GT median scaling")
METHODS.declare("pretrain-teacher", "depthbench.methods.pretrain_teacher:PretrainTeacher",
                "pretrain the relative inverse-depth teacher on synthetic worlds")

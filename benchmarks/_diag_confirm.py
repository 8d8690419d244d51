import os, sys, numpy as np
os.environ.setdefault("MUJOCO_GL", "egl")
sys.path.insert(0, "src")
from p2ag.decision.pick import default_pick_model
from p2ag.evaluation.trial import run_trial
from p2ag.sim.config import HarvestConfig, sim_pipeline
import p2ag.harvest.confirm as C
orig = C.ConfirmingLook.check
def check(self, robot, plan, target=None):
    res = orig(self, robot, plan, target)
    a = np.asarray(plan.approach_dir_base, float)
    print("confirm:", plan.fruit_id, "approach", np.round(a, 2), "elev(deg)", round(float(np.degrees(np.arcsin(-a[2]))), 1), res.ok, res.reason, res.p_ripe, res.offset_m)
    r = self.perception.process(res.frame, view="confirm")
    for o in r.observations:
        print("   obs", o.id, o.label, {k: round(v, 2) for k, v in o.label_probs.items()}, int(o.area_px), round(o.score, 2), o.depth_m and round(o.depth_m, 3))
    if target is not None:
        print("   target map views", {o.view: round(o.label_probs["ripe"], 2) for o in target.observations})
    import cv2; cv2.imwrite(f"out/bench/confirm_{plan.fruit_id}_{os.getpid()}.png", res.frame.rgb[:, :, ::-1])
    return res
C.ConfirmingLook.check = check
import p2ag.evaluation.trial as T
T.ConfirmingLook = C.ConfirmingLook
model = default_pick_model()
for s in map(int, sys.argv[1:]):
    tr = run_trial(s, model, "pipeline", HarvestConfig(), mode="map", pipeline=sim_pipeline())
    print(s, tr.loss_by_fruit, [(g.id, g.cls) for g in tr.gt if g.ripe_reachable])

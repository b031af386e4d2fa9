"""Measure the colour-depth misalignment of the 7-Scenes frames (../shared/data/real/7scenes_400).

7-Scenes colour and depth come from different Kinect sensors and are not registered. This fits the affine map
depth pixel → colour pixel (scale s about the principal point, shift t_x, t_y) that best aligns depth edges
(|∇ log d|, clipped) with colour edges (|∇ gray|, normalised), by grid search on the sum of their product over
every 10th frame, separately on the even and odd halves of those frames (the two fits must agree). The result
is ``rtdepth.data.readers.sevenscenes.REGISTRATION``.

    python benchmarks/sevenscenes_registration.py   # → benchmarks/results/sevenscenes_registration.json
"""
import sys
from pathlib import Path

REPO = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(REPO / "src"))
from rtdepth.utils import write_json_atomic  # noqa: E402

OUT = REPO / "benchmarks" / "results" / "sevenscenes_registration.json"
import cv2  # noqa: E402
import numpy as np  # noqa: E402
root=str(REPO.parent / "shared" / "data" / "real" / "7scenes_400" / "data")
E_c=[];E_d=[]
for i in range(0,400,10):
    rgb=cv2.imread(f"{root}/frame-{i:06d}.color.jpg",0).astype(np.float32)
    d=cv2.imread(f"{root}/frame-{i:06d}.depth.png",-1).astype(np.float32)
    d[(d==0)|(d==65535)]=np.nan
    gx=cv2.Sobel(rgb,cv2.CV_32F,1,0);gy=cv2.Sobel(rgb,cv2.CV_32F,0,1)
    ec=np.hypot(gx,gy); ec/=np.nanpercentile(ec,99)+1e-6
    ld=np.log(np.nan_to_num(d,nan=np.nanmedian(d)))
    dx=cv2.Sobel(ld,cv2.CV_32F,1,0);dy=cv2.Sobel(ld,cv2.CV_32F,0,1)
    ed=np.hypot(dx,dy); ed[np.isnan(d)]=0; ed=np.minimum(ed,1.0)
    E_c.append(ec);E_d.append(ed)
H,W=480,640
def score(s,tx,ty,idx):
    M=np.float32([[s,0,(1-s)*319.5+tx],[0,s,(1-s)*239.5+ty]])
    return sum(float((cv2.warpAffine(E_d[k],M,(W,H))[40:-40,40:-40]*E_c[k][40:-40,40:-40]).sum()) for k in idx)
res={}
for half,idx in (("even",range(0,40,2)),("odd",range(1,40,2))):
    best=max(((score(s,tx,ty,idx),s,tx,ty) for s in np.arange(0.86,0.97,0.01) for tx in range(-14,-3) for ty in range(-4,5,2)))
    res[half]=dict(score=best[0],s=round(float(best[1]),3),tx=best[2],ty=best[3],identity=score(1.0,0,0,idx))
    print(half,res[half],flush=True)
write_json_atomic(OUT, {"frames": "every 10th of 0..399; even and odd halves fitted separately", "grid": {"scale": "0.86..0.96 step 0.01", "tx": "-14..-4", "ty": "-4..4 step 2"}, "command": "python benchmarks/sevenscenes_registration.py", **res})

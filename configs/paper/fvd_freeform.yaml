# Paper Table "FVD Scores with Free-form Generation": a2a fvd config=paper/fvd_freeform (from pure noise, 25 DDIM
# steps, 9-frame videos, 1,000 per set over 7 seen / 7 unseen tasks; demos: a2a collect config=collect_fvd)
base: fvd
kinds: [freeform]
out_dir: outputs/paper/fvd_freeform

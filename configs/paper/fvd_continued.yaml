# Paper Table "FVD Scores with Continued Denoising": a2a fvd config=paper/fvd_continued (real 16-frame clips
# noised to 700, 10 DDIM steps; 1,000 videos per set over 7 seen / 7 unseen tasks; demos: a2a collect config=collect_fvd)
base: fvd
kinds: [continued]
out_dir: outputs/paper/fvd_continued

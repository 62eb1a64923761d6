# 00_body_model: the body model's facts, regions, joint maps, poses and shapes.
# Real model: set body_model_path to your SMPLX_NEUTRAL.npz (or export DEXAVATAR_SMPLX_MODEL).
body_model_path: ""
hand_vertex_file: ""          # MANO_SMPLX_vertex_ids.pkl, licensed model only
part_segmentation_file: ""    # smplx_vert_segmentation.json, licensed model only
turntable_views: 12
profiles:
  classroom:            # the notebook's defaults (JupyterLab)
    turntable_views: 12
  quick:
    turntable_views: 8
  full:
    turntable_views: 24

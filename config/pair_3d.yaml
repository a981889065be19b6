# A pair of feelers (beyond the paper): how a head's two antennae are coordinated
# (contour_net/model/pair.py, PAIR_PARAMS; docs/MODEL.md, "A pair of feelers"). Read by the
# offline engine as PairParams.from_file('config/pair_3d.yaml'); the model's own parameters stay
# in contour_net_3d.yaml.
pair:
  ros__parameters:
    coordination: attention_beside  # independent | territory | attention | attention_beside
    attention_speed: 0.25           # how fast a searching antenna drifts to its target [rad/s]
    shaft_guard: 2.0                # coupled modes: within this of the other shaft an antenna slides along it
    shafts: pass_through            # obstacles: a contact with the partner's shaft is no contact to the CPG (a real head's)

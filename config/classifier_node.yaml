# classifier_node: the 3D model the package ships, deciding after the paper's 35 contacts.
classifier_node:
  ros__parameters:
    model: default                              # path of a model .npz
    dims: 3                                     # 2D or 3D contact samples
    dt: 0.02                                    # control period: readings further apart than 1.5 dt start a new contact [s]
    contacts: 35                                # contacts per recognition
    confidence_threshold: 1.0                   # decide before `contacts` once the label's probability reaches this
    min_contacts: 10                            # fewest contacts for an early decision
    reject_unknown: false                       # publish `unknown` for an object unlike the trained ones (whole scans)
    object_size: 0.0                            # 2D only: the object size, the paper's third 2D component
    event_source: ''                            # the node whose oscillator events are taken; empty: the first that sends one
    head: single                                # single: antenna/...; pair: a head's two antennae (left/, right/), fused
    fusion_weight: 0.75                         # head pair: each antenna's posterior to this power before they multiply
    teach_scans: 10                             # after a name on antenna/teach, this many whole scans are learnt as it
    save_path: ''                               # where ~/save_model writes the learnt model (.npz); empty: it refuses
    save_on_exit: false                         # write the model to save_path on stop, if it learnt since the last save

robots:
  - name: arm4
    model_url: arm4.urdf
    base_frame: base_link
    end_effector_frame: tool0
    nominal_q: [0.0, 1.2, -1.6, -1.1]

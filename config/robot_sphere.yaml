# A 4.2 cm ball pinched between the side faces of fingers 1 and 2 (they stay parallel,
# 0.042 m apart, whatever the hand does) and pushed by the middle fingertip. The three
# fingertip "+y" faces cannot hold a ball: each finger moves in its own plane.
object:
  type: sphere
  radius: 0.021
  position: [0.7997, 0.0, 0.7119]
contacts: 3
friction_coefficient: 0.5
cone: nonlinear
max_iterations: 100
robot:
  contact_faces:
    - {link: finger_1_link_3, face: "+z"}
    - {link: finger_2_link_3, face: "-z"}
    - {link: finger_middle_link_3, face: "+y"}

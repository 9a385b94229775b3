# Contacts on the lateral surface of a 20 cm can standing on a table.
object:
  type: cylinder
  radius: 0.03
  height: 0.2
  position: [0.5, 0.0, 0.1]
contacts: 4
friction_coefficient: 0.5
cone: nonlinear

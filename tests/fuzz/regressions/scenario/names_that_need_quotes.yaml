name: "a #b: [c], \"q\" \\ \t~"
obstacles:
  - {name: "x, {y}", center: [0, 0, 1], size: [1, 1, 1]}
  - {name: "null", center: [3, 0, 1], size: [1, 1, 1]}

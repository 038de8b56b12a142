# expect: the top level must be a map
# line: 3
- just
- a list

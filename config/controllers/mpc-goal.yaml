description: >-
  Goal reaching only, no stability term: shows the task is not trivial.
base: _base

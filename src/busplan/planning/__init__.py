"""The planner: the planner's labelled space and corridors, body-point models, settings, the SQP,
the Plan result and online replanning. Built on core, world, qp and judge."""

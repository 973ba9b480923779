"""The zenoh swarm bus: messages declared once as data (:mod:`.messages` on :mod:`.schema`,
:mod:`.field_kinds` and :mod:`.wire`), the topic table with its keys (:mod:`.topics`), the
session of one agent and the simulator's feed (:mod:`.session`), configuration
(:mod:`.config`) and security (:mod:`.security`, the ACL example :mod:`.acl_example`).

A new message: declare it in :mod:`.messages` and give its topic a row in
:data:`.topics.TOPICS`; encoding, validation, keys, subscriptions and ACL rules follow (run
``python -m sitl_bridge.bus.acl_example`` if the feed's topics changed)."""

"""Watch a swarm in the browser: a live 3D page fed from zenoh, and replay of a finished run.

- :mod:`.server`: the HTTP + WebSocket server (``websockets``, the ``web`` extra) that serves
  the page from :mod:`static <sitl_bridge.web>` and pushes JSON messages to every open page;
- :mod:`.pages`: the JSON messages the page reads (``hello``, ``world``, ``status``, ``recording``);
- :mod:`.live`: a bridge from a :class:`~sitl_bridge.swarm.watch.SwarmWatcher` to the page;
- :mod:`.replay`: the messages of a recorded run (``world.jsonl``) for the page's time slider;
- :mod:`.scenario_box`: the scenario's box in metres, when the scenario is known.

The page (``static/index.html``, ``static/app.js``) draws with three.js, vendored under
``static/vendor/`` (see its README.md for the version and how to refresh it): no CDN, it works
offline.
"""

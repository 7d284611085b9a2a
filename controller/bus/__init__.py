"""The controller on Eclipse Zenoh (PROTOCOL.md): ``wbc-studio controller`` and its clients.

- ``protocol.py`` — keys, commands and events, pure (no Zenoh); ``command_decoding.py`` bytes → a validated
  command or a rejection; ``commands.py`` validated commands → callables the RT thread applies;
- ``state_record.py`` — the binary state record, its layout and the RT-side encoder; ``live.py`` the live
  settings the record reports; ``config_reply.py`` the answer of the config queryable;
- ``session.py`` — the controller's Zenoh side (publisher, queryable, command drain, events, liveliness);
  ``serve.py`` the paced controller as a Zenoh peer; ``zenoh_config.py`` loopback-only session settings;
- ``client.py`` — ``wbc-studio send`` and ``echo``.

May import: ``controller.runtime`` and everything below it.
"""

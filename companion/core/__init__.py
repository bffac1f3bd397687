"""The pure safety core: model (9), reference controller (10)/(22), composite CBF (13)-(17),
thrust barrier (18)-(19) and the safety-filter QP (23). No I/O, asyncio or clocks here."""

"""Trees that leave btuf and come in: BehaviorTree.CPP 4 XML and Groot2's ``.btlog`` run logs.

* ``mapping``: which BT.CPP node stands for which btuf node (the README's mapping table);
* ``xmltext``: the few XML elements btuf writes, and their text;
* ``btcpp_xml``: a btuf tree as BT.CPP 4 XML (``btuf export``);
* ``btcpp_import``: a BT.CPP 3 or 4 file as a btuf tree (``btuf import``);
* ``btlog``: a run's trace as BT.CPP's FileLogger2 log (``run --btlog``, ``export --trace``);
* ``btcpp_check``: loading an export with the real BT.CPP (``behaviortreepy``), for ``export --check``.

None of this is imported by the edit commands: only the commands that need it import it.
"""

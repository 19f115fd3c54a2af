"""BehaviorTree.CPP 4.10.0's built-in node models, as its own ``writeTreeNodesModelXML(factory, true)``
wrote them (../shared/btcpp/generated/models_builtin_and_custom.xml): ID → (category, ports), each
port (direction, name, type, default, description), in the order BT.CPP writes them.

Exports leave these out of a tree file's TreeNodesModel (Groot2 knows them); a ``.btlog`` carries
them, as BT.CPP's FileLogger2 does. Imports read the categories of the nodes they meet.
"""

BUILTIN = {
    'AlwaysFailure': ('Action', ()),
    'AlwaysSuccess': ('Action', ()),
    'AsyncFallback': ('Control', ()),
    'AsyncSequence': ('Control', ()),
    'Delay': ('Decorator', (('input', 'delay_msec', 'unsigned int', None, 'Tick the child after a few milliseconds'),)),
    'Fallback': ('Control', ()),
    'ForceFailure': ('Decorator', ()),
    'ForceSuccess': ('Decorator', ()),
    'IfThenElse': ('Control', ()),
    'Inverter': ('Decorator', ()),
    'KeepRunningUntilFailure': ('Decorator', ()),
    'LoopBool': ('Decorator', (('output', 'value', 'bool', None, None), ('input', 'if_empty', 'BT::NodeStatus', 'SUCCESS', 'Status to return if queue is empty: SUCCESS, FAILURE, SKIPPED'), ('inout', 'queue', 'BT::AnyTypeAllowed', None, None))),
    'LoopDouble': ('Decorator', (('output', 'value', 'double', None, None), ('input', 'if_empty', 'BT::NodeStatus', 'SUCCESS', 'Status to return if queue is empty: SUCCESS, FAILURE, SKIPPED'), ('inout', 'queue', 'BT::AnyTypeAllowed', None, None))),
    'LoopInt': ('Decorator', (('output', 'value', 'int', None, None), ('input', 'if_empty', 'BT::NodeStatus', 'SUCCESS', 'Status to return if queue is empty: SUCCESS, FAILURE, SKIPPED'), ('inout', 'queue', 'BT::AnyTypeAllowed', None, None))),
    'LoopString': ('Decorator', (('output', 'value', 'std::string', None, None), ('input', 'if_empty', 'BT::NodeStatus', 'SUCCESS', 'Status to return if queue is empty: SUCCESS, FAILURE, SKIPPED'), ('inout', 'queue', 'BT::AnyTypeAllowed', None, None))),
    'Parallel': ('Control', (('input', 'failure_count', 'int', '1', 'number of children that need to fail to trigger a FAILURE'), ('input', 'success_count', 'int', '-1', 'number of children that need to succeed to trigger a SUCCESS'))),
    'ParallelAll': ('Control', (('input', 'max_failures', 'int', '1', 'If the number of children returning FAILURE exceeds this value, ParallelAll returns FAILURE'),)),
    'Precondition': ('Decorator', (('input', 'else', 'BT::NodeStatus', 'FAILURE', 'Return status if condition is false'), ('input', 'if', 'std::string', None, None))),
    'ReactiveFallback': ('Control', ()),
    'ReactiveSequence': ('Control', ()),
    'Repeat': ('Decorator', (('input', 'num_cycles', 'int', None, 'Repeat a successful child up to N times. Use -1 to create an infinite loop.'),)),
    'RetryUntilSuccessful': ('Decorator', (('input', 'num_attempts', 'int', None, 'Execute again a failing child up to N times. Use -1 to create an infinite loop.'),)),
    'RunOnce': ('Decorator', (('input', 'then_skip', 'bool', 'true', 'If true, skip after the first execution, otherwise return the same NodeStatus returned once by the child.'),)),
    'Script': ('Action', (('input', 'code', 'std::string', None, 'Piece of code that can be parsed'),)),
    'ScriptCondition': ('Condition', (('input', 'code', 'BT::AnyTypeAllowed', None, 'Piece of code that can be parsed. Must return false or true'),)),
    'Sequence': ('Control', ()),
    'SequenceWithMemory': ('Control', ()),
    'SetBlackboard': ('Action', (('inout', 'output_key', 'BT::AnyTypeAllowed', None, 'Name of the blackboard entry where the value should be written'), ('input', 'value', 'BT::AnyTypeAllowed', None, 'Value to be written into the output_key'))),
    'SkipUnlessUpdated': ('Decorator', (('input', 'entry', 'BT::Any', None, 'Entry to check'),)),
    'Sleep': ('Action', (('input', 'msec', 'unsigned int', None, None),)),
    'SubTree': ('SubTree', (('input', '_autoremap', 'bool', 'false', 'If true, all the ports with the same name will be remapped'),)),
    'Switch2': ('Control', (('input', 'case_2', 'std::string', None, None), ('input', 'case_1', 'std::string', None, None), ('input', 'variable', 'std::string', None, None))),
    'Switch3': ('Control', (('input', 'case_3', 'std::string', None, None), ('input', 'case_2', 'std::string', None, None), ('input', 'case_1', 'std::string', None, None), ('input', 'variable', 'std::string', None, None))),
    'Switch4': ('Control', (('input', 'case_4', 'std::string', None, None), ('input', 'case_3', 'std::string', None, None), ('input', 'case_2', 'std::string', None, None), ('input', 'case_1', 'std::string', None, None), ('input', 'variable', 'std::string', None, None))),
    'Switch5': ('Control', (('input', 'case_5', 'std::string', None, None), ('input', 'case_4', 'std::string', None, None), ('input', 'case_3', 'std::string', None, None), ('input', 'case_2', 'std::string', None, None), ('input', 'case_1', 'std::string', None, None), ('input', 'variable', 'std::string', None, None))),
    'Switch6': ('Control', (('input', 'case_5', 'std::string', None, None), ('input', 'case_4', 'std::string', None, None), ('input', 'case_6', 'std::string', None, None), ('input', 'case_3', 'std::string', None, None), ('input', 'case_2', 'std::string', None, None), ('input', 'case_1', 'std::string', None, None), ('input', 'variable', 'std::string', None, None))),
    'Timeout': ('Decorator', (('input', 'msec', 'unsigned int', None, 'After a certain amount of time, halt() the child if it is still running.'),)),
    'TryCatch': ('Control', (('input', 'catch_on_halt', 'bool', 'false', 'If true, execute the catch child when the node is halted during the try-block'),)),
    'UnsetBlackboard': ('Action', (('input', 'key', 'std::string', None, 'Key of the entry to remove'),)),
    'WaitValueUpdate': ('Decorator', (('input', 'entry', 'BT::Any', None, 'Entry to check'),)),
    'WasEntryUpdated': ('Action', (('input', 'entry', 'BT::Any', None, 'Entry to check'),)),
    'WhileDoElse': ('Control', ()),
}

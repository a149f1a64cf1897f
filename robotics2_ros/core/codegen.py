"""Inline straight-line float functions into one generated Python function.

A hot loop over a model written as small Python functions pays for every call, every tuple
passed between them and every formula that the configuration leaves unused. This module reads
such functions once (their syntax tree, through ``inspect``), binds the constants of one
configuration, inlines the nested calls and emits one block of assignments in which

* every name is assigned once (the names of each inlined call are renamed apart);
* an assignment whose value is a name or a number is propagated, not emitted;
* a subexpression of numbers only is folded, an operand that cannot change a float is dropped
  (``x - 0.0``, ``x * 1.0``, see ``_simplify``), and an assignment nobody reads is dropped;
* an expression that occurs more than once (after inlining) is computed once.

Every emitted operation is one of the source's, on the same operands in the same order, so the
generated code returns bit for bit what calling the source functions returns; what can change is
only that an exception an unused, dropped expression would have raised is no longer raised.

Accepted source functions (``SourceError`` otherwise):

* positional parameters only, bound either to an argument of the generated function or, at
  generation time, to a number, to a *constant bundle* (any object whose attributes read in the
  body are numbers or bools, e.g. a namedtuple: ``p.m2`` becomes the literal) or to another
  accepted function (called in the body, it is inlined); ``functools.partial`` binds some;
* a body of assignments to a name or a tuple of names, and one final ``return`` of an
  expression or a tuple of expressions; a docstring is allowed;
* expressions of numbers, names, ``+ - * / **``, unary ``-``/``+``, calls of the ``math``
  functions in ``PURE_FUNCTIONS`` and calls of accepted functions, which may return a tuple;
* ``a if test else b`` where ``test`` is a constant of the generation (a bundle attribute):
  the branch not taken is not generated. This is how a source skips a term that a
  configuration makes zero, rather than multiplying it by zero.

Never imports numpy or rclpy.
"""

import ast
from collections import Counter
from dataclasses import dataclass
import functools
import inspect
import itertools
import math
import operator
import sys
import textwrap
import types

#: ``math`` functions the source may call; generated code calls them by these names.
PURE_FUNCTIONS = {name: getattr(math, name) for name in (
    'atan2', 'cos', 'exp', 'hypot', 'log', 'sin', 'sqrt', 'tan')}

_NAME_OF_PURE = {function: name for name, function in PURE_FUNCTIONS.items()}

# Expressions are hashable tuples, so that equal expressions are equal keys:
#   ('n', name)                  a name of the generated code
#   ('k', repr(value), value)    a number (the repr tells 0.0 from -0.0)
#   (op, left, right)            op in _BINARY
#   ('neg', operand), ('pos', operand)
#   ('call', function name, (arguments, ...))
_BINARY = {ast.Add: '+', ast.Sub: '-', ast.Mult: '*', ast.Div: '/', ast.Pow: '**'}
_UNARY = {ast.USub: 'neg', ast.UAdd: 'pos'}
_APPLY = {'+': operator.add, '-': operator.sub, '*': operator.mul, '/': operator.truediv,
          '**': operator.pow, 'neg': operator.neg, 'pos': operator.pos}
# Python's precedence levels of the emitted forms (higher binds tighter).
_PRECEDENCE = {'+': 1, '-': 1, '*': 2, '/': 2, 'neg': 3, 'pos': 3, '**': 4}
_ATOM = 5


class SourceError(TypeError):
    """A function given to the generator is not an accepted straight-line source."""


@dataclass(frozen=True)
class Block:
    """One inlined call: ``lines`` (assignments, in order) and its ``results``.

    ``results`` holds the source text of each returned value (a name or a number literal), a
    tuple when the function returns a tuple.
    """

    lines: tuple
    results: object


@dataclass(frozen=True)
class _Parsed:
    params: tuple
    statements: tuple
    result: ast.expr
    where: str


class _Many(tuple):
    """The values of a tuple expression or of a call returning one (not a bundle)."""


@functools.lru_cache(maxsize=None)
def _parse(function):
    """Return the ``_Parsed`` form of ``function`` (a plain Python function), checked."""
    where = f'{function.__module__}.{function.__qualname__}'
    try:
        source = textwrap.dedent(inspect.getsource(function))
    except (OSError, TypeError) as exc:
        raise SourceError(f'{where}: source not available ({exc})') from exc
    definition = ast.parse(source).body[0]
    if not isinstance(definition, ast.FunctionDef):
        raise SourceError(f'{where}: not a def statement')
    args = definition.args
    if (args.posonlyargs or args.vararg or args.kwonlyargs or args.kwarg or args.defaults
            or definition.decorator_list):
        raise SourceError(f'{where}: only plain positional parameters are accepted')
    body = list(definition.body)
    if body and isinstance(body[0], ast.Expr) and isinstance(body[0].value, ast.Constant):
        body = body[1:]  # docstring
    if not body or not isinstance(body[-1], ast.Return) or body[-1].value is None:
        raise SourceError(f'{where}: the body must end with a return of a value')
    for statement in body[:-1]:
        if not (isinstance(statement, ast.Assign) and len(statement.targets) == 1 and (
                isinstance(statement.targets[0], ast.Name) or (
                    isinstance(statement.targets[0], ast.Tuple)
                    and all(isinstance(e, ast.Name) for e in statement.targets[0].elts)))):
            raise SourceError(f'{where}, line {statement.lineno}: only assignments to a name '
                              'or a tuple of names are accepted before the return')
    return _Parsed(tuple(a.arg for a in args.args), tuple(body[:-1]), body[-1].value, where)


def _unwrap(function):
    """Return ``(plain function, leading arguments, keyword arguments)`` of a (partial) call."""
    args, keywords = (), {}
    while isinstance(function, functools.partial):
        args = function.args + args
        keywords = {**function.keywords, **keywords}
        function = function.func
    if not isinstance(function, types.FunctionType):
        raise SourceError(f'{function!r} is not a Python function')
    return function, args, keywords


def _is_number(value):
    return isinstance(value, (int, float)) and not isinstance(value, bool)


def _number(value, where):
    if not _is_number(value) or not math.isfinite(value):
        raise SourceError(f'{where}: {value!r} is not a finite number')
    return ('k', repr(value), value)


def _is_expression(value):
    # Exactly a tuple: a namedtuple is a bundle, a _Many several values.
    return type(value) is tuple and bool(value) and isinstance(value[0], str) and (
        value[0] in _APPLY or value[0] in ('n', 'k', 'call'))


def _is_trivial(expression):
    return expression[0] in ('n', 'k')


def _is_literal(expression, text):
    return expression[0] == 'k' and expression[1] == text


def _simplify(op, left, right):
    """Return ``left op right``, folded when both are numbers, or an operand it leaves as is.

    ``x - 0.0``, ``x + -0.0``, ``-0.0 + x``, ``x * 1.0``, ``1.0 * x`` and ``x / 1.0`` are
    ``x`` bit for bit (signed zeros, infinities and NaN included). ``x + 0.0`` is not (-0.0 +
    0.0 is 0.0), nor is ``x * 0.0``: those stay. ``x / c`` with ``c`` a power of two becomes
    ``x * (1 / c)``: the reciprocal is exact, so both are the same correctly rounded quotient
    (and Python 3.11 specializes float multiplication, not division).
    """
    if left[0] == 'k' and right[0] == 'k':
        folded = _fold(_APPLY[op], left[2], right[2])
        if folded is not None:
            return folded
    if (op == '-' and _is_literal(right, '0.0')) or (op == '+' and _is_literal(right, '-0.0')) \
            or (op in ('*', '/') and _is_literal(right, '1.0')):
        return left
    if (op == '+' and _is_literal(left, '-0.0')) or (op == '*' and _is_literal(left, '1.0')):
        return right
    if op == '/' and right[0] == 'k' and _exact_reciprocal(right[2]) is not None:
        return ('*', left, _number(_exact_reciprocal(right[2]), 'reciprocal'))
    return (op, left, right)


def _exact_reciprocal(value):
    """Return ``1 / value`` if ``value`` is a float power of two with a normal reciprocal."""
    if type(value) is not float or not math.isfinite(value) or value == 0.0:
        return None
    if math.frexp(abs(value))[0] != 0.5:
        return None
    reciprocal = 1.0 / value
    return reciprocal if math.isfinite(reciprocal) and abs(reciprocal) >= sys.float_info.min \
        else None


def _fold(function, *values):
    """Return ``function(*values)`` as a number expression; None if it fails or is not finite."""
    try:
        value = function(*values)
    except (ArithmeticError, ValueError):
        return None
    return ('k', repr(value), value) if _is_number(value) and math.isfinite(value) else None


class Generator:
    """Inline accepted functions into blocks of one generated function (see the module doc).

    Parameters
    ----------
    reserved : iterable of str
        Names the generated function uses itself (its arguments, its loop variables): no
        inlined name takes them.
    """

    def __init__(self, reserved=()):
        self._used = set(reserved) | set(PURE_FUNCTIONS)
        self._counter = itertools.count()
        self._statements = []

    def _fresh(self, base):
        while True:
            name = f'{base}_{next(self._counter)}'
            if name not in self._used:
                self._used.add(name)
                return name

    def block(self, function, *arguments):
        """Inline ``function(*arguments)``; return its ``Block``.

        ``arguments`` are the source text of names or numbers of the generated code (a str),
        or values bound at generation (a number, a constant bundle, an accepted function),
        after the arguments a ``functools.partial`` already binds.
        """
        bindings = []
        for argument in arguments:
            if isinstance(argument, str):
                node = ast.parse(argument, mode='eval').body
                if isinstance(node, ast.Name):
                    bindings.append(('n', node.id))
                else:
                    value = ast.literal_eval(node)
                    if not _is_number(value):
                        raise SourceError(f'argument {argument!r} is not a name or a number')
                    bindings.append(_number(value, 'argument'))
            else:
                bindings.append(argument)
        self._statements = []
        results = self._call(function, bindings)
        many = isinstance(results, _Many)
        outputs = tuple(results) if many else (results,)
        for output in outputs:
            if not _is_expression(output):
                raise SourceError(f'{function!r} returns {output!r}, not a number')
        statements, outputs = _signs(_live(self._statements, outputs), outputs)
        statements, outputs = _common_subexpressions(statements, outputs, self._fresh)
        statements = _inline_single_uses(statements, outputs)
        lines = tuple(f'{name} = {_text(value)}' for name, value in statements)
        texts = tuple(_text(output) for output in outputs)
        return Block(lines, texts if many else texts[0])

    # ------------------------------------------------------------- inlining
    def _call(self, function, bindings):
        function, leading, keywords = _unwrap(function)
        parsed = _parse(function)
        bindings = list(leading) + list(bindings)
        names = parsed.params
        if len(bindings) > len(names):
            raise SourceError(f'{parsed.where}: {len(bindings)} arguments for {len(names)} '
                              'parameters')
        scope = dict(zip(names, bindings))
        for name, value in keywords.items():
            if name not in names or name in scope:
                raise SourceError(f'{parsed.where}: bad keyword binding {name!r}')
            scope[name] = value
        missing = [name for name in names if name not in scope]
        if missing:
            raise SourceError(f'{parsed.where}: parameters {missing} are not bound')
        context = (scope, function.__globals__, parsed.where)
        for statement in parsed.statements:
            target = statement.targets[0]
            value = self._value(statement.value, context)
            if isinstance(target, ast.Tuple):
                if not (isinstance(value, _Many) and len(value) == len(target.elts)):
                    raise SourceError(f'{parsed.where}, line {statement.lineno}: cannot unpack '
                                      f'into {len(target.elts)} names')
                for element, item in zip(target.elts, value):
                    scope[element.id] = self._assign(element.id, item, parsed.where)
            else:
                scope[target.id] = self._assign(target.id, value, parsed.where)
        result = self._value(parsed.result, context)
        if isinstance(result, _Many):
            return _Many(self._assign('out', item, parsed.where) for item in result)
        return self._assign('out', result, parsed.where)

    def _assign(self, base, value, where):
        if not _is_expression(value):
            raise SourceError(f'{where}: {base} must be a number, got {value!r}')
        if _is_trivial(value):
            return value
        name = self._fresh(base)
        self._statements.append((name, value))
        return ('n', name)

    def _value(self, node, context):
        """Return the inlined form of ``node``.

        That is an expression, a ``_Many`` of them, or a bound object (a bundle, a function, a
        module, a bool) for a name that is not a number.
        """
        scope, namespace, where = context
        if isinstance(node, ast.Constant):
            return _number(node.value, where)
        if isinstance(node, ast.Name):
            if node.id in scope:
                value = scope[node.id]
            elif node.id in namespace:
                value = namespace[node.id]
            else:
                raise SourceError(f'{where}: unknown name {node.id!r}')
            return _number(value, f'{where}: {node.id}') if _is_number(value) else value
        if isinstance(node, ast.Attribute):
            owner = self._value(node.value, context)
            if _is_expression(owner) or isinstance(owner, _Many):
                raise SourceError(f'{where}: attribute {node.attr!r} of a number')
            value = getattr(owner, node.attr)
            return _number(value, f'{where}: .{node.attr}') if _is_number(value) else value
        if isinstance(node, ast.IfExp):
            test = self._value(node.test, context)
            if _is_expression(test) and test[0] == 'k':
                test = test[2]
            if not isinstance(test, (bool, int, float)):
                raise SourceError(f'{where}, line {node.lineno}: the condition of an if '
                                  'expression must be a constant of the generation')
            return self._value(node.body if test else node.orelse, context)
        if isinstance(node, ast.Tuple):
            return _Many(self._expression(e, context) for e in node.elts)
        if isinstance(node, ast.BinOp) and type(node.op) in _BINARY:
            return _simplify(_BINARY[type(node.op)], self._expression(node.left, context),
                             self._expression(node.right, context))
        if isinstance(node, ast.UnaryOp) and type(node.op) in _UNARY:
            op, operand = _UNARY[type(node.op)], self._expression(node.operand, context)
            folded = _fold(_APPLY[op], operand[2]) if operand[0] == 'k' else None
            return folded or (op, operand)
        if isinstance(node, ast.Call) and not node.keywords:
            function = self._value(node.func, context)
            if function in _NAME_OF_PURE:
                arguments = tuple(self._expression(a, context) for a in node.args)
                folded = (_fold(function, *(a[2] for a in arguments))
                          if all(a[0] == 'k' for a in arguments) else None)
                return folded or ('call', _NAME_OF_PURE[function], arguments)
            arguments = []
            for argument in node.args:
                value = self._value(argument, context)
                if isinstance(value, _Many):
                    raise SourceError(f'{where}: a tuple passed as one argument')
                arguments.append(self._assign('arg', value, where)
                                 if _is_expression(value) else value)
            return self._call(function, arguments)
        raise SourceError(f'{where}, line {getattr(node, "lineno", "?")}: '
                          f'{type(node).__name__} is not accepted')

    def _expression(self, node, context):
        value = self._value(node, context)
        if not _is_expression(value):
            raise SourceError(f'{context[2]}: {ast.unparse(node)} is not a number')
        return value


def _children(expression):
    kind = expression[0]
    if kind in ('n', 'k'):
        return ()
    if kind == 'call':
        return expression[2]
    return expression[1:]


def _names(expression, into):
    if expression[0] == 'n':
        into.add(expression[1])
    else:
        for child in _children(expression):
            _names(child, into)
    return into


def _live(statements, outputs):
    """Drop the assignments that no output depends on."""
    needed = set()
    for output in outputs:
        _names(output, needed)
    kept = []
    for name, value in reversed(statements):
        if name in needed:
            kept.append((name, value))
            _names(value, needed)
    return kept[::-1]


def _signs(statements, outputs):
    """Push negations through ``*`` and ``/`` and absorb them into ``+`` and ``-``.

    Every rewrite is an IEEE identity that holds bit for bit, signed zeros included: ``(-a) *
    b`` and ``a / (-b)`` are ``-(a * b)`` and ``-(a / b)`` (the sign of a product is the
    exclusive or of the signs, the rounding symmetric), ``a - (-b)`` is ``a + b`` and ``a +
    (-b)`` is ``a - b`` (that is how IEEE defines subtraction), ``(-a) + b`` is ``b - a``
    (addition commutes) and ``(-a) - (-b)`` is ``b - a``. A name whose value is negated
    holds the value without the sign, and its readers take the sign over; the sign is written
    out only where nothing absorbs it: an operand of ``**`` or of a ``math`` function, ``(-a) -
    b`` and ``(-a) + (-b)`` (``-(a + b)`` differs from them in the sign of a zero sum), and the
    outputs.
    """
    negated = {}

    def split(expression):
        """Return ``(sign, magnitude)``: ``expression == -magnitude`` when ``sign``."""
        kind = expression[0]
        if kind == 'n':
            return negated.get(expression[1], False), expression
        if kind == 'k':
            if math.copysign(1.0, expression[2]) < 0.0:
                return True, ('k', repr(-expression[2]), -expression[2])
            return False, expression
        if kind in ('neg', 'pos'):
            sign, magnitude = split(expression[1])
            return sign != (kind == 'neg'), magnitude
        if kind == 'call':
            return False, ('call', expression[1], tuple(whole(a) for a in expression[2]))
        (left_sign, left), (right_sign, right) = split(expression[1]), split(expression[2])
        if kind in ('*', '/'):
            return left_sign != right_sign, (kind, left, right)
        if kind == '**':
            return False, (kind, whole(expression[1]), whole(expression[2]))
        if kind == '-':
            right_sign = not right_sign  # a - b is a + (-b)
        if not left_sign:
            return False, ('-' if right_sign else '+', left, right)
        if not right_sign:
            return False, ('-', right, left)
        return False, ('-', ('neg', left), right)

    def whole(expression):
        sign, magnitude = split(expression)
        return _negate(magnitude) if sign else magnitude

    result = []
    for name, value in statements:
        sign, magnitude = split(value)
        if _is_trivial(magnitude) and sign:
            magnitude = _negate(magnitude)
            sign = False
        negated[name] = sign
        result.append((name, magnitude))
    return result, tuple(whole(output) for output in outputs)


def _negate(expression):
    if expression[0] == 'k':
        return ('k', repr(-expression[2]), -expression[2])
    return ('neg', expression)


def _count(expression, counts):
    if expression[0] not in ('n', 'k'):
        counts[expression] += 1
        for child in _children(expression):
            _count(child, counts)


def _common_subexpressions(statements, outputs, fresh):
    """Compute every repeated subexpression once (it is the same float every time).

    Returns ``(statements, outputs)``: an assignment whose whole value was computed before
    becomes an alias of that name, a repeated inner subexpression a temporary assigned just
    before its first use. Repeated until nothing changes (an alias can reveal new repeats).
    """
    while True:
        new_statements, new_outputs = _one_pass(statements, outputs, fresh)
        if new_statements == statements and new_outputs == outputs:
            return statements, outputs
        statements, outputs = new_statements, new_outputs


def _rebuild(expression, children):
    kind = expression[0]
    if kind == 'call':
        return ('call', expression[1], tuple(children))
    return (kind, *children)


def _one_pass(statements, outputs, fresh):
    counts = Counter()
    for _, value in statements:
        _count(value, counts)
    available, alias, result, temporaries = {}, {}, [], set()

    def rewrite(expression, root):
        kind = expression[0]
        if kind == 'k':
            return expression
        if kind == 'n':
            return ('n', alias.get(expression[1], expression[1]))
        if expression in available:
            return ('n', available[expression])
        new = _rebuild(expression, [rewrite(c, False) for c in _children(expression)])
        if counts[expression] > 1 and not root:
            name = fresh('cse')
            temporaries.add(name)
            result.append((name, new))
            available[expression] = name
            return ('n', name)
        return new

    for name, value in statements:
        new = rewrite(value, True)
        if new[0] == 'n':
            alias[name] = new[1]
            continue
        if counts[value] > 1:
            available[value] = name
        result.append((name, new))
    outputs = tuple(rewrite(output, True) for output in outputs)
    # A temporary read only once (its other occurrences were inside a repeated parent) goes
    # back where it is read.
    uses = Counter()
    for expression in [value for _, value in result] + list(outputs):
        _uses(expression, uses)
    single = {name: value for name, value in result if name in temporaries and uses[name] == 1}
    if single:
        result = [(name, _substitute(value, single)) for name, value in result
                  if name not in single]
    return result, outputs


def _inline_single_uses(statements, outputs):
    """Put a name read once, not an output, back into the expression that reads it.

    The same tree, so the same operations on the same operands; what changes is that CPython
    stores and loads no local for it and can reuse the intermediate float in place.
    """
    uses = Counter()
    for expression in [value for _, value in statements] + list(outputs):
        _uses(expression, uses)
    kept = {name for output in outputs for name in _names(output, set())}
    single = {name: value for name, value in statements
              if uses[name] == 1 and name not in kept}
    if not single:
        return statements
    return [(name, _substitute(value, single)) for name, value in statements
            if name not in single]


def _uses(expression, uses):
    if expression[0] == 'n':
        uses[expression[1]] += 1
    else:
        for child in _children(expression):
            _uses(child, uses)


def _substitute(expression, values):
    """Return ``expression`` with the names in ``values`` replaced by their expressions."""
    if expression[0] == 'n':
        value = values.get(expression[1])
        return expression if value is None else _substitute(value, values)
    if expression[0] == 'k':
        return expression
    return _rebuild(expression, [_substitute(c, values) for c in _children(expression)])


def _precedence(expression):
    kind = expression[0]
    if kind == 'k':
        return _PRECEDENCE['neg'] if expression[1].startswith('-') else _ATOM
    return _PRECEDENCE.get(kind, _ATOM)


def _text(expression):
    """Return Python source that parses back into ``expression`` (same tree, same order)."""
    kind = expression[0]
    if kind == 'n':
        return expression[1]
    if kind == 'k':
        return expression[1]
    if kind == 'call':
        return f'{expression[1]}({", ".join(_text(a) for a in expression[2])})'
    level = _PRECEDENCE[kind]
    if kind in ('neg', 'pos'):
        operand = expression[1]
        text = _text(operand)
        if _precedence(operand) <= level:
            text = f'({text})'
        return ('-' if kind == 'neg' else '+') + text
    left, right = expression[1], expression[2]
    left_text, right_text = _text(left), _text(right)
    # Left-associative operators need parentheses on the right at the same level; ``**`` is
    # right-associative and binds tighter than a unary minus on its left: (-a) ** b.
    if _precedence(left) < level or (kind == '**' and _precedence(left) <= level):
        left_text = f'({left_text})'
    if _precedence(right) <= level and not (kind == '**' and _precedence(right) > level):
        right_text = f'({right_text})'
    return f'{left_text} {kind} {right_text}'


@functools.lru_cache(maxsize=256)
def _code(source):
    return compile(source, '<robotics2_ros.core.codegen>', 'exec')


def compile_source(source, namespace):
    """Execute generated ``source`` in a copy of ``namespace`` (plus ``PURE_FUNCTIONS``).

    Returns the resulting namespace; the compiled code is cached by its text.
    """
    scope = {'__builtins__': __builtins__, **PURE_FUNCTIONS, **namespace}
    exec(_code(source), scope)  # noqa: S102 - the text is generated here, never user input
    return scope


def compile_function(function, name=None):
    """Return ``function`` (an accepted source, or a partial of one) generated as one function.

    The parameters left unbound become the generated function's arguments, in order; it
    returns what ``function`` returns (a tuple or a number) and its ``__doc__`` holds the
    generated source.
    """
    plain, leading, keywords = _unwrap(function)
    params = _parse(plain).params[len(leading):]
    arguments = [p for p in params if p not in keywords]
    generator = Generator(reserved=arguments)
    block = generator.block(function, *arguments)
    name = name or plain.__name__.lstrip('_')
    results = block.results
    returned = ('(' + ', '.join(results) + (',' if len(results) == 1 else '') + ')'
                if isinstance(results, tuple) else results)
    body = ''.join(f'    {line}\n' for line in block.lines)
    source = f'def {name}({", ".join(arguments)}):\n{body}    return {returned}\n'
    generated = compile_source(source, {})[name]
    generated.__doc__ = f'Generated from {_parse(plain).where}:\n\n{source}'
    return generated

"""A kernel whose cache numba cannot place still compiles and runs, with one warning."""
import warnings

from agv_agent.jit_cache import JitCacheWarning, _warn_no_cache, kernel

# numba places a cache beside a function's source file; a function made by exec has none,
# which fails the same way as a read-only install with no writable HOME
SOURCE = '''
@kernel(nogil=True)
def add_one(x):
    return x + 1

@kernel()
def double(x):
    return x * 2
'''


def test_kernels_without_a_cache_location_compile_with_one_warning():
    _warn_no_cache.cache_clear()
    ns = {"kernel": kernel}
    with warnings.catch_warnings(record=True) as caught:
        warnings.simplefilter("always")          # counts every call, not Python's once-rule
        exec(compile(SOURCE, "<no file>", "exec"), ns)
    assert [w.category for w in caught] == [JitCacheWarning]
    assert "NUMBA_CACHE_DIR" in str(caught[0].message)
    assert ns["add_one"](41) == 42 and ns["double"](2.5) == 5.0
    # compiled, not the Python function: numba's dispatcher holds the machine code
    assert ns["add_one"].signatures and ns["double"].signatures


def test_a_kernel_in_a_writable_tree_is_cached():
    from agv_agent.mapping import bilinear

    assert bilinear.sample_edge_padded._cache.__class__.__name__ != "NullCache"

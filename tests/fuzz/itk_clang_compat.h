// Fuzz preset only (clang): Debian's ITK 5.2 headers were generated for GCC alone and stop with
// "Unsupported compiler" under clang. Force-included before every file: where ITK's headers are
// on the include path, this includes ITK's compiler detection once, as GCC 12 would see it (its
// include guard then keeps ITK from including it again). Clang implements everything it selects.
#ifndef DDM_TESTS_FUZZ_ITK_CLANG_COMPAT_H_
#define DDM_TESTS_FUZZ_ITK_CLANG_COMPAT_H_
#if defined(__clang__) && defined(__has_include)
#if __has_include(<itk_compiler_detection.h>)
#pragma clang diagnostic push
#pragma clang diagnostic ignored "-Wbuiltin-macro-redefined"
#pragma push_macro("__clang__")
#pragma push_macro("__GNUC__")
#pragma push_macro("__GNUC_MINOR__")
#undef __clang__
#undef __GNUC__
#undef __GNUC_MINOR__
#define __GNUC__ 12
#define __GNUC_MINOR__ 2
#include <itk_compiler_detection.h>
#pragma pop_macro("__GNUC_MINOR__")
#pragma pop_macro("__GNUC__")
#pragma pop_macro("__clang__")
#pragma clang diagnostic pop
#endif
#endif
#endif  // DDM_TESTS_FUZZ_ITK_CLANG_COMPAT_H_

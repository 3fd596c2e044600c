import Foundation

extension SmartPoserError {
    /// An Apple framework's error as the package reports it: on Linux, a stand-in's `unavailable` becomes
    /// `platformUnavailable`; everything else (and every error on Apple platforms) passes unchanged.
    static func fromPlatform(_ error: Error) -> Error {
        #if os(Linux)
        if case let StandInError.unavailable(what) = error { return SmartPoserError.platformUnavailable(what) }
        #endif
        return error
    }
}
